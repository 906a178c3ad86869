# The hostile-traffic program: the real uwb-server under every attack at once while honest
# clients work (tests/hostile/hostile_main.cc; README "Hostile traffic"). Not a unit test: the
# test command (deploy/test.sh) runs it for 120 s against the Release binary; under a sanitizer
# its memory figures would measure the sanitizer.
add_executable(hostile hostile_main.cc attackers.cc)
target_link_libraries(hostile PRIVATE uwb_soak_parts)
target_compile_definitions(hostile PRIVATE UWB_SERVER_BINARY="$<TARGET_FILE:uwb-server>")
uwb_strict(hostile)
add_dependencies(hostile uwb-server)
set_property(GLOBAL APPEND PROPERTY UWB_TEST_PROGRAMS hostile)
