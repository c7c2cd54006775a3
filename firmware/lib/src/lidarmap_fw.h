// lidarmap firmware core: include this one header from a sketch (Arduino library detection).
#pragma once
#include "lidarmap_fw/angles.hpp"
#include "lidarmap_fw/auth.hpp"
#include "lidarmap_fw/bytes.hpp"
#include "lidarmap_fw/crc32.hpp"
#include "lidarmap_fw/encoder.hpp"
#include "lidarmap_fw/gyro.hpp"
#include "lidarmap_fw/motor.hpp"
#include "lidarmap_fw/protocol.hpp"
#include "lidarmap_fw/robot.hpp"
#include "lidarmap_fw/sha256.hpp"
#include "lidarmap_fw/text.hpp"
#include "lidarmap_fw/x4.hpp"
