"""Generated from proto/pfnn/locomotion/v1/locomotion.proto by tools/gen_proto.py; do not edit."""
