# Eigen and nanoflann come from the system (Debian: libeigen3-dev, libnanoflann-dev).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(nanoflann REQUIRED)
