# Transport-free service logic. Filled in by the server issue.
add_library(deltamap_api STATIC src/api_info.cc)
target_include_directories(deltamap_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_api PUBLIC deltamap_index deltamap_storage)
