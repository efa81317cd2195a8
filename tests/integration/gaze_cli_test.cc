// `ensemble gaze` as a user runs it (in progress).
#include <gtest/gtest.h>

TEST(GazeCli, Placeholder) { SUCCEED(); }
