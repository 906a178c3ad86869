# The MQTT publisher: topics, payloads (protobuf JSON of proto/uwb/v1/mqtt.proto) and the
# latest-wins outbox are pure (uwb_mqtt_core, testable without a broker); the publisher adapts
# them to Eclipse Mosquitto's client library (Debian's libmosquitto-dev).
find_package(PkgConfig REQUIRED)
pkg_check_modules(MOSQUITTO REQUIRED IMPORTED_TARGET GLOBAL libmosquitto)

add_library(uwb_mqtt_core options.cc outbox.cc payloads.cc topics.cc)
target_include_directories(uwb_mqtt_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_mqtt_core PUBLIC uwb_storage uwb_proto uwb_proto_json uwb_wire absl::status absl::statusor
  absl::strings absl::flat_hash_map)
uwb_strict(uwb_mqtt_core)

add_library(uwb_mqtt publisher.cc)
target_link_libraries(uwb_mqtt PUBLIC uwb_mqtt_core uwb_live uwb_util PRIVATE PkgConfig::MOSQUITTO)
uwb_strict(uwb_mqtt)
