#pragma once
// CRC-32 as IEEE 802.3 / zlib define it: polynomial 0x04C11DB7 reflected (0xEDB88320),
// initial value and final XOR 0xFFFFFFFF. Check value of "123456789": 0xCBF43926.
// Bitwise (no 1 KiB table) so that it fits the UNO; the frames it guards are short.
#include <stddef.h>
#include <stdint.h>

namespace lidarmap_fw {

// Continue a CRC: start with crc32_update(0, ...) and chain the returned value.
uint32_t crc32_update(uint32_t crc, const uint8_t* data, size_t n);
inline uint32_t crc32(const uint8_t* data, size_t n) { return crc32_update(0, data, n); }

}  // namespace lidarmap_fw
