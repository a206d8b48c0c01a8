# Beast transport, metrics, config and main (deltamapd).
find_package(Boost 1.74 REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)  # no version: the package ships no version file
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
# The web console's files, compiled in (regenerated when one changes).
set(DELTAMAP_UI_FILES index.html app.js style.css)
string(REPLACE ";" "," ui_files "${DELTAMAP_UI_FILES}")  # a ';' would split the argument
set(ui_deps "")
foreach(f IN LISTS DELTAMAP_UI_FILES)
  list(APPEND ui_deps ${CMAKE_CURRENT_SOURCE_DIR}/ui/${f})
endforeach()
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/ui_assets.cc
  COMMAND ${CMAKE_COMMAND} -DOUT=${CMAKE_CURRENT_BINARY_DIR}/ui_assets.cc -DDIR=${CMAKE_CURRENT_SOURCE_DIR}/ui
          -DFILES=${ui_files} -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_ui.cmake
  DEPENDS ${ui_deps} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_ui.cmake
  COMMENT "Embedding the web console (server/ui)")
add_library(deltamap_server STATIC src/version.cc src/http_server.cc src/address_ledger.cc src/work_pool.cc src/request_parts.cc src/http_call.cc src/etcd_client.cc src/backup_puller.cc src/group_member.cc src/build_resume.cc src/backup_health.cc src/metrics.cc src/process_stats.cc src/ui.cc
                                   ${CMAKE_CURRENT_BINARY_DIR}/ui_assets.cc)
target_include_directories(deltamap_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_server PUBLIC deltamap_api
                      PRIVATE Boost::headers prometheus-cpp::core nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(deltamap_server PRIVATE DELTAMAP_VERSION="${PROJECT_VERSION}")

add_executable(deltamapd src/main.cc)
target_link_libraries(deltamapd PRIVATE deltamap_server nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(deltamapd PRIVATE DELTAMAP_VERSION="${PROJECT_VERSION}")
