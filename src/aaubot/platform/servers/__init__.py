"""The platform's processes: emulation, CAN server (sensor server 1 + actuator server),
RS485 server (sensor server 2), IMU server, TCP mirror, supervisor (seed 4.3-4.5)."""
