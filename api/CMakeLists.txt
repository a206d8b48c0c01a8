# Transport-free service logic: the map store (index/ + storage/ glue) and,
# with the server issue, the REST surface.
find_package(nlohmann_json 3.11 CONFIG REQUIRED)
add_library(deltamap_api STATIC src/map_store.cc src/matcher.cc src/rest.cc src/session.cc)
target_include_directories(deltamap_api PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_api PUBLIC deltamap_index deltamap_storage PRIVATE nlohmann_json::nlohmann_json)
