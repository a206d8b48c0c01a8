# RocksDB engine and key layout of the map store (docs/storage_format.md).
find_package(RocksDB CONFIG REQUIRED)
add_library(deltamap_storage STATIC src/keys.cc src/kv_store.cc src/disk_space.cc)
target_include_directories(deltamap_storage PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(deltamap_storage PUBLIC deltamap_base PRIVATE RocksDB::rocksdb-shared Threads::Threads)
