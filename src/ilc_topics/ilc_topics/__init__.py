"""The topic contract of ilc-ros: names and QoS (qos), field conversion and validation (validation)."""
