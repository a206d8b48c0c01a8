add_subdirectory(base)

# Portable library: no ISA flags beyond the compiler's default (x86-64 baseline).
add_library(deltamap_index STATIC)
target_sources(deltamap_index PRIVATE
  src/descriptors.cc
  src/eval.cc
  src/exact_index.cc
  src/flann_index.cc
  src/gemm.cc
  src/map_space.cc
  src/matrix.cc
  src/npy.cc
  src/pca.cc
  src/seq_filter.cc
  src/sparse_filter.cc
  src/seqmatch.cc
  src/stress.cc
  src/synthetic.cc
  src/velocity_model.cc)
target_include_directories(deltamap_index PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                          PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(deltamap_index PUBLIC deltamap_base
                                     PRIVATE Eigen3::Eigen flann::flann_cpp OpenMP::OpenMP_CXX Threads::Threads)
target_compile_definitions(deltamap_index PRIVATE EIGEN_NO_DEBUG)
set_target_properties(deltamap_index PROPERTIES POSITION_INDEPENDENT_CODE ON)
# OpenMP must reach the final link of anything using the static library.
target_link_libraries(deltamap_index INTERFACE OpenMP::OpenMP_CXX)

if(DELTAMAP_AVX2_KERNELS AND CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64")
  # The same Eigen GEMM built for AVX2/FMA and for AVX-512, each in its own
  # shared library with hidden visibility, so their Eigen instantiations can
  # never replace the portable ones (or each other) at link time. gemm.cc
  # picks one at run time from CPUID; the default build stays portable.
  foreach(isa avx2 avx512)
    add_library(deltamap_gemm_${isa} SHARED src/kernels/gemm_simd.cc)
    target_compile_definitions(deltamap_gemm_${isa} PRIVATE DELTAMAP_ISA=${isa})
    target_compile_options(deltamap_gemm_${isa} PRIVATE -fvisibility=hidden -fvisibility-inlines-hidden)
    target_compile_definitions(deltamap_gemm_${isa} PRIVATE EIGEN_NO_DEBUG)
    target_link_libraries(deltamap_gemm_${isa} PRIVATE Eigen3::Eigen OpenMP::OpenMP_CXX)
    target_link_options(deltamap_gemm_${isa} PRIVATE -Wl,-Bsymbolic)
    target_link_libraries(deltamap_index PUBLIC deltamap_gemm_${isa})
  endforeach()
  target_compile_options(deltamap_gemm_avx2 PRIVATE -mavx2 -mfma)
  # GCC 12's own avx512fintrin.h trips -Wmaybe-uninitialized inside Eigen's kernels.
  target_compile_options(deltamap_gemm_avx512 PRIVATE -mavx512f -mavx512dq -mavx512vl -mfma -Wno-maybe-uninitialized)
  target_compile_definitions(deltamap_index PRIVATE DELTAMAP_HAVE_AVX2_KERNEL=1)
endif()
