# Transport-free service logic.
#  deltamap_api_wire: the value types and the JSON wire codec, shared with
#                     the C++ clients (no storage, no sessions).
#  deltamap_api:      the map store (index/ + storage/ glue), sessions,
#                     matching and the REST handlers.
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
find_package(ZLIB REQUIRED)  # crc32_z: the traverse records' frames_crc32

add_library(deltamap_api_wire STATIC src/map_types.cc src/session_types.cc src/wire.cc src/wire_frames.cc src/wire_sessions.cc)
target_include_directories(deltamap_api_wire PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_api_wire PUBLIC deltamap_index PRIVATE nlohmann_json::nlohmann_json)

add_library(deltamap_api STATIC
  src/backups.cc
  src/backup_files.cc
  src/build_pool.cc
  src/candidate_search.cc
  src/catalog.cc
  src/follower.cc
  src/frame_stream.cc
  src/handler_util.cc
  src/map_record.cc
  src/map_store.cc
  src/map_store_copy.cc
  src/matcher.cc
  src/rest.cc
  src/work_estimate.cc
  src/routes_admin.cc
  src/router.cc
  src/routes_maps.cc
  src/routes_match.cc
  src/routes_probes.cc
  src/routes_sessions.cc
  src/routes_traverses.cc
  src/place_match.cc
  src/sequence_stage.cc
  src/session.cc
  src/session_memory.cc
  src/stage_dense_filter.cc
  src/stage_raw.cc
  src/stage_seqmatch.cc
  src/stage_sparse_filter.cc
  src/snapshot_loader.cc
  src/staging.cc
  src/traverse_build.cc)
target_include_directories(deltamap_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_api PUBLIC deltamap_api_wire deltamap_index deltamap_storage  # map_store.h names storage::Engine
                                   PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB)
