# Map store (RocksDB). Filled in by the map-store issue; until then the
# library carries only the component's identity so the layering is wired.
add_library(deltamap_storage STATIC src/storage_info.cc)
target_include_directories(deltamap_storage PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_storage PUBLIC deltamap_base)
