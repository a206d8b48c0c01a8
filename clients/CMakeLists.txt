# Client libraries and the `deltamap` CLI. Offline commands link index/.
add_library(deltamap_clients STATIC src/files.cc src/offline.cc)
target_include_directories(deltamap_clients PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_clients PUBLIC deltamap_index)

add_executable(deltamap cli/main.cc)
target_link_libraries(deltamap PRIVATE deltamap_clients)
