# The MQTT feed: the pure parts alone (mqtt_core_tests), then the publisher in the real server
# against real Mosquitto brokers on loopback (mqtt_broker_tests; skipped without mosquitto).
uwb_test(mqtt_core_tests SOURCES mqtt_core_test.cc LIBS uwb_mqtt_core)

uwb_test(mqtt_broker_tests
  SOURCES mqtt_broker_test.cc broker.cc ../rpc/server_process.cc
  LIBS uwb_test_server uwb_sim PkgConfig::TEST_HTTPLIB)
target_compile_definitions(mqtt_broker_tests PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
add_dependencies(mqtt_broker_tests uwb-server)
