# deltamap on loopback behind Debian's nginx, HAProxy and etcd
# (docs/scaling.md): the ring and a replica group, with real deltamapd
# processes and the files of deploy/ unchanged (deploy/setup.sh installs
# nginx, haproxy, etcd-server and etcd-client with policy-rc.d, so none of
# their own daemons starts). Bounded: 240 s at most (measured 10 s).
find_program(DELTAMAP_NGINX nginx PATHS /usr/sbin REQUIRED)
find_program(DELTAMAP_HAPROXY haproxy PATHS /usr/sbin REQUIRED)
find_program(DELTAMAP_ETCD etcd REQUIRED)
find_program(DELTAMAP_ETCDCTL etcdctl REQUIRED)
add_test(NAME cluster
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/cluster_test.py $<TARGET_FILE:deltamapd>
                 $<TARGET_FILE:deltamap> ${PROJECT_SOURCE_DIR})
set_tests_properties(cluster PROPERTIES TIMEOUT 300 ENVIRONMENT "PATH=/usr/sbin:/usr/bin:/bin")
# A replica group on etcd: three members elect their writer, kill -9 of the
# writer during streaming and during an upload, rejoins on empty disks, a
# revoked lease, a build killed with its writer (tests/cluster/group_test.py).
# Bounded: 240 s (measured 41-47 s).
# A sanitizer build runs it with smaller uploads and builds (--sanitizer).
set(group_test_args "")
if(DELTAMAP_SANITIZE)
  set(group_test_args --sanitizer)
endif()
add_test(NAME group_failover
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/group_test.py $<TARGET_FILE:deltamapd>
                 $<TARGET_FILE:deltamap> ${PROJECT_SOURCE_DIR} ${group_test_args})
set_tests_properties(group_failover PROPERTIES TIMEOUT 500 ENVIRONMENT "PATH=/usr/sbin:/usr/bin:/bin")
# The same with --backup-transfer http: each member keeps its own backup
# directory and followers copy the writer's over HTTP (no shared volume).
add_test(NAME group_failover_http
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/group_test.py $<TARGET_FILE:deltamapd>
                 $<TARGET_FILE:deltamap> ${PROJECT_SOURCE_DIR} --transfer http ${group_test_args})
set_tests_properties(group_failover_http PROPERTIES TIMEOUT 500 ENVIRONMENT "PATH=/usr/sbin:/usr/bin:/bin")
