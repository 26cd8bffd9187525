"""XVision-style tracking on images only: windows, basic features, feature networks, correspondence."""

import cv2

# The tracker's OpenCV calls work on small windows: handing each to a thread pool costs more than it
# saves, and on two cores the pool's threads contend with rendering and physics. Measured on the
# floppy stereo network: 0.83-1.02 ms with OpenCV's two threads, 0.73 ms with one; marker detection
# on a whole frame is no slower (16 ms either way).
cv2.setNumThreads(1)
