// ASSERT_OK / EXPECT_OK for Status values, for every test suite.
#pragma once

#include <gtest/gtest.h>

#include "deltamap/base/status.h"

#define ASSERT_OK(expr)                    \
  do {                                     \
    const ::deltamap::Status s_ = (expr);  \
    ASSERT_TRUE(s_.ok()) << s_.ToString(); \
  } while (0)
#define EXPECT_OK(expr)                    \
  do {                                     \
    const ::deltamap::Status s_ = (expr);  \
    EXPECT_TRUE(s_.ok()) << s_.ToString(); \
  } while (0)
