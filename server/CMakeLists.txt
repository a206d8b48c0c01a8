# Beast transport, config, metrics and main (deltamapd). Filled in by the server issue.
add_library(deltamap_server STATIC src/version.cc)
target_include_directories(deltamap_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_server PUBLIC deltamap_api)
target_compile_definitions(deltamap_server PRIVATE DELTAMAP_VERSION="${PROJECT_VERSION}")
