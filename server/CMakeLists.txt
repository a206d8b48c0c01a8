# Beast transport, metrics, config and main (deltamapd).
find_package(Boost 1.74 REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)  # no version: the package ships no version file
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
add_library(deltamap_server STATIC src/version.cc src/http_server.cc src/metrics.cc src/process_stats.cc)
target_include_directories(deltamap_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_server PUBLIC deltamap_api
                      PRIVATE Boost::headers prometheus-cpp::core nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(deltamap_server PRIVATE DELTAMAP_VERSION="${PROJECT_VERSION}")

add_executable(deltamapd src/main.cc)
target_link_libraries(deltamapd PRIVATE deltamap_server nlohmann_json::nlohmann_json Threads::Threads)
target_compile_definitions(deltamapd PRIVATE DELTAMAP_VERSION="${PROJECT_VERSION}")
