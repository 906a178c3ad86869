# Live positioning: committed samples -> ranges -> trilateration -> position history. No gRPC.
add_library(uwb_live position_tracker.cc tag_clock.cc tag_epochs.cc fix_writer.cc)
target_include_directories(uwb_live PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_live PUBLIC uwb_positioning uwb_storage uwb_util absl::flat_hash_map)
uwb_strict(uwb_live)
