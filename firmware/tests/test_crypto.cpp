// CRC-32 against its standard check value; SHA-256 against FIPS 180-4 examples and
// HMAC-SHA256 against RFC 4231.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "lidarmap_fw/crc32.hpp"
#include "lidarmap_fw/sha256.hpp"

using namespace lidarmap_fw;

namespace {
std::vector<uint8_t> bytes(const std::string& s) { return std::vector<uint8_t>(s.begin(), s.end()); }
std::vector<uint8_t> unhex(const std::string& h) {
  std::vector<uint8_t> out;
  for (size_t i = 0; i + 1 < h.size(); i += 2) out.push_back(static_cast<uint8_t>(std::stoi(h.substr(i, 2), nullptr, 16)));
  return out;
}
std::string hex(const uint8_t* p, size_t n) {
  static const char* d = "0123456789abcdef";
  std::string s;
  for (size_t i = 0; i < n; ++i) {
    s += d[p[i] >> 4];
    s += d[p[i] & 15];
  }
  return s;
}
std::string sha_hex(const std::vector<uint8_t>& m) {
  uint8_t out[32];
  sha256(m.data(), m.size(), out);
  return hex(out, 32);
}
std::string hmac_hex(const std::vector<uint8_t>& key, const std::vector<uint8_t>& m) {
  uint8_t out[32];
  hmac_sha256(key.data(), key.size(), m.data(), m.size(), out);
  return hex(out, 32);
}
}  // namespace

TEST(Crc32, CheckValue) {
  auto m = bytes("123456789");
  EXPECT_EQ(crc32(m.data(), m.size()), 0xCBF43926u);
  EXPECT_EQ(crc32(nullptr, 0), 0u);
  // chaining equals one pass
  EXPECT_EQ(crc32_update(crc32(m.data(), 4), m.data() + 4, 5), 0xCBF43926u);
}

TEST(Sha256, Fips180Examples) {
  EXPECT_EQ(sha_hex(bytes("abc")), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha_hex(bytes("")), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha_hex(bytes("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq")),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  // one million 'a' (FIPS 180-2 appendix B.3), fed in uneven pieces
  Sha256 s;
  std::vector<uint8_t> chunk(997, 'a');
  size_t left = 1000000;
  while (left > 0) {
    size_t n = left < chunk.size() ? left : chunk.size();
    s.update(chunk.data(), n);
    left -= n;
  }
  uint8_t out[32];
  s.finish(out);
  EXPECT_EQ(hex(out, 32), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, PaddingBoundaries) {
  // 55, 56 and 64 bytes straddle the length field of the last block
  EXPECT_EQ(sha_hex(std::vector<uint8_t>(55, 'a')), "9f4390f8d30c2dd92ec9f095b65e2b9ae9b0a925a5258e241c9f1e910f734318");
  EXPECT_EQ(sha_hex(std::vector<uint8_t>(56, 'a')), "b35439a4ac6f0948b6d6f9e3c6af0f5f590ce20f1bde7090ef7970686ec6738a");
  EXPECT_EQ(sha_hex(std::vector<uint8_t>(64, 'a')), "ffe054fe7ae0cb6dc65c3af9b61d5209f439851db43d0ba5997337df154668eb");
}

TEST(HmacSha256, Rfc4231) {
  // test case 1
  EXPECT_EQ(hmac_hex(std::vector<uint8_t>(20, 0x0b), bytes("Hi There")),
            "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7");
  // test case 2
  EXPECT_EQ(hmac_hex(bytes("Jefe"), bytes("what do ya want for nothing?")),
            "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843");
  // test case 3
  EXPECT_EQ(hmac_hex(std::vector<uint8_t>(20, 0xaa), std::vector<uint8_t>(50, 0xdd)),
            "773ea91e36800e46854db8ebd09181a72959098b3ef8c122d9635514ced565fe");
  // test case 4
  EXPECT_EQ(hmac_hex(unhex("0102030405060708090a0b0c0d0e0f10111213141516171819"), std::vector<uint8_t>(50, 0xcd)),
            "82558a389a443c0ea4cc819899f2083a85f0faa3e578f8077a2e3ff46729665b");
  // test case 6: a key longer than the block is hashed first
  EXPECT_EQ(hmac_hex(std::vector<uint8_t>(131, 0xaa), bytes("Test Using Larger Than Block-Size Key - Hash Key First")),
            "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54");
  // test case 7
  EXPECT_EQ(hmac_hex(std::vector<uint8_t>(131, 0xaa),
                     bytes("This is a test using a larger than block-size key and a larger than block-size data. The key "
                           "needs to be hashed before being used by the HMAC algorithm.")),
            "9b09ffa71b942fcb27635fbcd5b0e944bfdc63644f0713938a7f51535c3a35e2");
}

TEST(HmacSha256, ConstantTimeCompare) {
  uint8_t a[4] = {1, 2, 3, 4}, b[4] = {1, 2, 3, 5};
  EXPECT_TRUE(equal_constant_time(a, a, 4));
  EXPECT_FALSE(equal_constant_time(a, b, 4));
  EXPECT_TRUE(equal_constant_time(a, b, 3));
}
