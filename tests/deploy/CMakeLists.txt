# deploy/'s Kubernetes manifests, kustomization and compose file against the
# server and the OpenAPI spec (python3-yaml); Kubernetes is not in Debian 12,
# so they are checked, not applied.
add_test(NAME deploy_manifests
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/manifests_test.py ${PROJECT_SOURCE_DIR}
                 $<TARGET_FILE:deltamapd>)
# The placement watcher's guards and writer pointing, against stand-ins.
add_test(NAME placement_watcher COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/watcher_test.py
                                        ${PROJECT_SOURCE_DIR})
