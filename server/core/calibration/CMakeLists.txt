# The calibration engine: pure C++ (Eigen), no gRPC, protobuf or SQLite.
