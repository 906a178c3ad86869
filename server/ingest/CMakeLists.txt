# What the server accepts from gateways: batch and per-sample policy, without gRPC.
add_library(uwb_ingest ingest_policy.cc)
target_include_directories(uwb_ingest PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(uwb_ingest PUBLIC uwb_core uwb_storage)
uwb_strict(uwb_ingest)
