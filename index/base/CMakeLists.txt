add_library(deltamap_base STATIC)
target_sources(deltamap_base PRIVATE status.cc bytes.cc)
target_include_directories(deltamap_base PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
