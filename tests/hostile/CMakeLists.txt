# The hostile-traffic program: the real uwb-server under every attack at once while honest
# clients work (tests/hostile/hostile_main.cc; README "Hostile traffic"). Not a unit test:
# deploy/test.sh runs it for 120 s; hostile.short below catches what breaks it sooner.
add_executable(hostile hostile_main.cc attackers.cc)
target_link_libraries(hostile PRIVATE uwb_soak_parts)
target_compile_definitions(hostile PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
uwb_strict(hostile)
add_dependencies(hostile uwb-server)
set_property(GLOBAL APPEND PROPERTY UWB_TEST_PROGRAMS hostile)
add_test(NAME hostile.short COMMAND hostile --seconds 45 --seed 3)
set_tests_properties(hostile.short PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE)
