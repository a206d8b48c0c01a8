# Client libraries and the `deltamap` CLI. Offline analysis commands link
# index/; `deltamap store` (offline store administration) links api/.
add_library(deltamap_clients STATIC src/files.cc src/offline.cc)
target_include_directories(deltamap_clients PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_clients PUBLIC deltamap_index)

add_library(deltamap_clients_store STATIC src/store_commands.cc)
target_link_libraries(deltamap_clients_store PUBLIC deltamap_clients deltamap_api)

add_executable(deltamap cli/main.cc)
target_link_libraries(deltamap PRIVATE deltamap_clients deltamap_clients_store)
