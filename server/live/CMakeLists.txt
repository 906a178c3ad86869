# Live positioning: committed samples -> each tag's epochs -> fixes (server/core/positioning) ->
# watchers and the position history: the threads, queues and deadlines. No gRPC.
add_library(uwb_live fix_writer.cc position_tracker.cc)
target_include_directories(uwb_live PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_live PUBLIC uwb_positioning uwb_storage uwb_util absl::flat_hash_map)
uwb_strict(uwb_live)
