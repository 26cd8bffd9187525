"""XVision-style tracking on images only: windows, basic features, feature networks, correspondence."""
