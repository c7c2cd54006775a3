// lidarmap ESP32 firmware: YDLiDAR X4 on UART2, MPU6050 on I2C, the UNO on UART1, the PC on
// Wi-Fi TCP port 80 (as the thesis's program). Everything it decides is in the portable
// lidarmap_fw::Bridge (firmware/lib, host-tested); this sketch only moves bytes and the clock.
// It cannot be compiled offline here (no ESP32 toolchain in Debian): see README.md.
#include <HardwareSerial.h>
#include <WiFi.h>
#include <Wire.h>
#include <lidarmap_fw.h>

const char* kSsid = "your-ssid";
const char* kPassword = "your-password";
const uint16_t kPort = 80;
const uint8_t kLidarMotorPin = 2;  // M_SCTP: 10 kHz, 8-bit PWM, duty 167/255 = about 8 Hz
const uint8_t kLidarMotorDuty = 167;
const int kUnoRx = 4, kUnoTx = 5;  // UART1 to the UNO at 9600 baud, as the thesis

HardwareSerial lidar_serial(2);
HardwareSerial uno_serial(1);
WiFiServer server(kPort);
WiFiClient client;

struct ClientOut : lidarmap_fw::ByteSink {
  void write(const uint8_t* d, size_t n) {
    if (client && client.connected()) client.write(d, n);
  }
};
struct UnoOut : lidarmap_fw::ByteSink {
  void write(const uint8_t* d, size_t n) { uno_serial.write(d, n); }
};
ClientOut pc_out;
UnoOut uno_out;
lidarmap_fw::Bridge bridge(lidarmap_fw::default_bridge_params(), pc_out, uno_out);

void mpu_write(uint8_t reg, uint8_t value) {
  Wire.beginTransmission(lidarmap_fw::mpu6050::kAddress);
  Wire.write(reg);
  Wire.write(value);
  Wire.endTransmission();
}

bool mpu_read_gyro_z(int16_t& raw) {
  Wire.beginTransmission(lidarmap_fw::mpu6050::kAddress);
  Wire.write(lidarmap_fw::mpu6050::kRegGyroZoutH);
  if (Wire.endTransmission(false) != 0 || Wire.requestFrom(lidarmap_fw::mpu6050::kAddress, (uint8_t)2) != 2) return false;
  const uint8_t high = Wire.read(), low = Wire.read();
  raw = lidarmap_fw::gyro_z_raw(high, low);
  return true;
}

void setup() {
  lidar_serial.begin(128000);
  uno_serial.begin(9600, SERIAL_8N1, kUnoRx, kUnoTx);
  ledcAttach(kLidarMotorPin, 10000, 8);
  ledcWrite(kLidarMotorPin, kLidarMotorDuty);
  lidar_serial.write(lidarmap_fw::kX4CommandStartScan, 2);
  Wire.begin();
  mpu_write(lidarmap_fw::mpu6050::kRegPwrMgmt1, lidarmap_fw::mpu6050::kPwrMgmt1ClockPllX);
  mpu_write(lidarmap_fw::mpu6050::kRegGyroConfig, lidarmap_fw::mpu6050::kGyroConfigFs500);
  WiFi.begin(kSsid, kPassword);
  server.begin();
  client.setNoDelay(true);
}

void loop() {
  uint8_t buf[256];
  if (!client || !client.connected()) {
    if (client) bridge.on_pc_disconnected(micros());
    client = server.accept();
    if (client) {
      client.setNoDelay(true);
      bridge.on_pc_connected(micros());
    }
  }
  int n;
  while (client && (n = client.read(buf, sizeof buf)) > 0) bridge.on_pc_bytes(buf, n, micros());
  while ((n = lidar_serial.read(buf, sizeof buf)) > 0) bridge.on_lidar_bytes(buf, n, micros());
  while ((n = uno_serial.read(buf, sizeof buf)) > 0) bridge.on_uno_bytes(buf, n, micros());
  static uint32_t last_gyro_us = 0;
  int16_t raw;
  if (micros() - last_gyro_us >= 1000 && mpu_read_gyro_z(raw)) {  // 1 kHz, as the calibration
    last_gyro_us = micros();
    bridge.on_gyro_raw(raw, last_gyro_us);
  }
  bridge.tick(micros());
}
