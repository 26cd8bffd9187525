"""XVision-style tracking on images only: windows, basic features, feature networks, correspondence."""

import cv2

# The tracker's OpenCV calls work on small regions (a marker's crop, its sides' profiles): handing
# each to a thread pool costs more than it saves, and on two cores the pool's threads contend with
# rendering and physics. Measured side by side: a tracked marker 0.94 ms median with one thread
# against 1.02 ms with two; a whole-frame marker detection is no slower (16 ms either way).
cv2.setNumThreads(1)
