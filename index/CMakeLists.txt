add_subdirectory(base)

# Portable library: no ISA flags beyond the compiler's default (x86-64 baseline).
add_library(deltamap_index STATIC)
target_sources(deltamap_index PRIVATE
  src/descriptors.cc
  src/eval.cc
  src/exact_index.cc
  src/flann_index.cc
  src/gemm.cc
  src/matrix.cc
  src/npy.cc
  src/pca.cc
  src/seqmatch.cc
  src/synthetic.cc)
target_include_directories(deltamap_index PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                          PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(deltamap_index PUBLIC deltamap_base
                                     PRIVATE Eigen3::Eigen flann::flann_cpp OpenMP::OpenMP_CXX Threads::Threads)
target_compile_definitions(deltamap_index PRIVATE EIGEN_NO_DEBUG)
set_target_properties(deltamap_index PROPERTIES POSITION_INDEPENDENT_CODE ON)
# OpenMP must reach the final link of anything using the static library.
target_link_libraries(deltamap_index INTERFACE OpenMP::OpenMP_CXX)

if(DELTAMAP_AVX2_KERNELS AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  # The same Eigen GEMM built for AVX2/FMA, in its own shared library with
  # hidden visibility so its Eigen instantiations cannot replace the portable
  # ones at link time. Used only when the CPU reports avx2 and fma.
  add_library(deltamap_gemm_avx2 SHARED src/kernels/gemm_avx2.cc)
  target_compile_options(deltamap_gemm_avx2 PRIVATE -mavx2 -mfma -fvisibility=hidden -fvisibility-inlines-hidden)
  target_compile_definitions(deltamap_gemm_avx2 PRIVATE EIGEN_NO_DEBUG)
  target_link_libraries(deltamap_gemm_avx2 PRIVATE Eigen3::Eigen OpenMP::OpenMP_CXX)
  target_link_options(deltamap_gemm_avx2 PRIVATE -Wl,-Bsymbolic)
  target_link_libraries(deltamap_index PUBLIC deltamap_gemm_avx2)
  target_compile_definitions(deltamap_index PRIVATE DELTAMAP_HAVE_AVX2_KERNEL=1)
endif()
