# recorder parameters for launch/rpr.launch.py (the bag directory defaults to
# bags/record-<UTC time>; it must not exist yet).
recorder:
  ros__parameters:
    compression: zstd
