// lidarmap UNO firmware: motors (L298N) and wheel encoders (LM393). Everything it decides is
// in the portable lidarmap_fw::Robot (firmware/lib, host-tested); this sketch only moves bytes,
// pins and the clock. It speaks both protocols on its UART to the ESP32: the thesis's text
// lines "0".."4" (so the original ESP32 program works unchanged) and framed commands.
#include <lidarmap_fw.h>

// L298N: ENA/ENB take the PWM, IN1..IN4 the direction of the left and right pairs.
const uint8_t kLeftPwmPin = 5, kLeftIn1 = 7, kLeftIn2 = 8;
const uint8_t kRightPwmPin = 6, kRightIn1 = 9, kRightIn2 = 10;
// LM393 outputs on the two external-interrupt pins.
const uint8_t kLeftEncoderPin = 2, kRightEncoderPin = 3;
// 9600 baud as the thesis's ESP32 program (EspSerial.begin(9600)).
const unsigned long kBaud = 9600;
// Optional pre-shared key (PROTOCOL.md, "Authentication"): leave empty for an open robot.
const char kKey[] = "";

struct SerialOut : lidarmap_fw::ByteSink {
  void write(const uint8_t* data, size_t n) { Serial.write(data, n); }
};
SerialOut serial_out;
lidarmap_fw::Robot robot(lidarmap_fw::default_robot_params(), serial_out);

// Pulse times are queued by the interrupts and handed to the Robot from loop(), so that the
// Robot is only ever touched from one context.
const uint8_t kQueue = 8;  // power of two
struct PulseQueue {
  volatile uint32_t t[kQueue];
  volatile uint8_t head, tail;
};
PulseQueue left_pulses, right_pulses;

void push_pulse(PulseQueue& q) {
  const uint8_t next = (q.head + 1) & (kQueue - 1);
  if (next == q.tail) return;  // full: the loop is late; the RPM window absorbs it
  q.t[q.head] = micros();
  q.head = next;
}
void on_left_edge() { push_pulse(left_pulses); }
void on_right_edge() { push_pulse(right_pulses); }

bool pop_pulse(PulseQueue& q, uint32_t& t) {
  noInterrupts();
  const bool any = q.tail != q.head;
  if (any) {
    t = q.t[q.tail];
    q.tail = (q.tail + 1) & (kQueue - 1);
  }
  interrupts();
  return any;
}

void drive(const lidarmap_fw::SideOutput& s, uint8_t pwm_pin, uint8_t in1, uint8_t in2) {
  digitalWrite(in1, s.direction > 0 ? HIGH : LOW);
  digitalWrite(in2, s.direction < 0 ? HIGH : LOW);
  analogWrite(pwm_pin, s.direction == 0 ? 0 : s.pwm);
}

void setup() {
  const uint8_t outputs[6] = {kLeftPwmPin, kLeftIn1, kLeftIn2, kRightPwmPin, kRightIn1, kRightIn2};
  for (uint8_t i = 0; i < 6; ++i) {
    pinMode(outputs[i], OUTPUT);
    digitalWrite(outputs[i], LOW);
  }
  pinMode(kLeftEncoderPin, INPUT_PULLUP);
  pinMode(kRightEncoderPin, INPUT_PULLUP);
  attachInterrupt(digitalPinToInterrupt(kLeftEncoderPin), on_left_edge, RISING);
  attachInterrupt(digitalPinToInterrupt(kRightEncoderPin), on_right_edge, RISING);
  if (sizeof kKey > 1) robot.set_key(reinterpret_cast<const uint8_t*>(kKey), sizeof kKey - 1);
  Serial.begin(kBaud);
}

void loop() {
  uint32_t t;
  while (pop_pulse(left_pulses, t)) robot.on_left_pulse(t);
  while (pop_pulse(right_pulses, t)) robot.on_right_pulse(t);
  while (Serial.available() > 0) robot.on_byte(static_cast<uint8_t>(Serial.read()), micros());
  const lidarmap_fw::MotorOutput& out = robot.tick(micros());
  drive(out.left, kLeftPwmPin, kLeftIn1, kLeftIn2);
  drive(out.right, kRightPwmPin, kRightIn1, kRightIn2);
}
