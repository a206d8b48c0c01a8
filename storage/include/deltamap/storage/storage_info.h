// Identity of the storage component (format version of the map store).
#pragma once
namespace deltamap::storage {
// The on-disk format version this build writes (docs/storage_format.md, once it exists).
int StorageFormatVersion();
}  // namespace deltamap::storage
