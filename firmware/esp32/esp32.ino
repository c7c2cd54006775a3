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
// One client drives, the others observe (the Bridge decides); a connection beyond the last
// slot gets the Bridge's BUSY line and is closed.
WiFiClient clients[lidarmap_fw::kMaxPcClients];
bool slot_used[lidarmap_fw::kMaxPcClients];

struct ClientOut : lidarmap_fw::ByteSink {
  size_t slot = 0;
  void write(const uint8_t* d, size_t n) {
    WiFiClient& c = clients[slot];
    if (c && c.connected()) c.write(d, n);
  }
};
struct UnoOut : lidarmap_fw::ByteSink {
  void write(const uint8_t* d, size_t n) { uno_serial.write(d, n); }
};
ClientOut pc_out[lidarmap_fw::kMaxPcClients];
UnoOut uno_out;
lidarmap_fw::Bridge bridge(lidarmap_fw::default_bridge_params(), pc_out[0], uno_out);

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
  for (size_t i = 0; i < lidarmap_fw::kMaxPcClients; ++i) {
    pc_out[i].slot = i;
    if (i) bridge.set_pc_sink(i, pc_out[i]);
  }
}

void accept_clients() {
  for (size_t i = 0; i < lidarmap_fw::kMaxPcClients; ++i) {
    if (slot_used[i] && !clients[i].connected()) {
      bridge.on_pc_disconnected(i, micros());
      clients[i].stop();
      slot_used[i] = false;
    }
  }
  WiFiClient next = server.accept();
  if (!next) return;
  next.setNoDelay(true);
  const int slot = bridge.free_slot();
  if (slot < 0) {
    char line[160];
    next.write(reinterpret_cast<const uint8_t*>(line), bridge.busy_line(line, sizeof line));
    next.stop();
    return;
  }
  char name[lidarmap_fw::kMaxClientName];
  snprintf(name, sizeof name, "%s:%u", next.remoteIP().toString().c_str(), static_cast<unsigned>(next.remotePort()));
  clients[slot] = next;
  slot_used[slot] = true;
  bridge.on_pc_connected(slot, micros(), name);
}

void loop() {
  uint8_t buf[256];
  accept_clients();
  int n;
  for (size_t i = 0; i < lidarmap_fw::kMaxPcClients; ++i)
    while (slot_used[i] && (n = clients[i].read(buf, sizeof buf)) > 0) bridge.on_pc_bytes(i, buf, n, micros());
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
