"""The OpenCV-Python equivalent of `legcal camera` on one folder, for the wall-time comparison
in benches/camera_vs_opencv_python.sh: detect (findChessboardCorners + cornerSubPix), then
calibrateCameraExtended. Prints the RMS so that both sides can be seen to do the same work."""
import glob
import sys

import cv2
import numpy as np

folder, cols, rows, square = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
pattern = (cols, rows)
grid = np.zeros((cols * rows, 3), np.float32)
grid[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
object_points, image_points, size = [], [], None
for path in sorted(glob.glob(folder + "/*.jpg") + glob.glob(folder + "/*.png")):
    grey = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if grey is None:
        continue
    size = grey.shape[::-1]
    found, corners = cv2.findChessboardCorners(grey, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not found:
        continue
    corners = cv2.cornerSubPix(grey, corners, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-4))
    object_points.append(grid)
    image_points.append(corners)
rms, *_ = cv2.calibrateCameraExtended(object_points, image_points, size, None, None)
print(f"opencv-python: {len(image_points)} views, RMS {rms:.4f} px")
