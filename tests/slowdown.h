// SPDX-License-Identifier: Apache-2.0
//
// How many times slower than a release build this build runs the code the
// tests exercise: 1, or the sanitizer presets' figure (CMake's
// DIVERLINK_TEST_SLOWDOWN). Tests stretch the time they give that code by
// it (a stream's deadline, an open timeout, a recording's frame interval),
// since a sanitizer's slowdown is no bug. No test asserts how fast
// anything runs.

#ifndef DIVERLINK_TESTS_SLOWDOWN_H_
#define DIVERLINK_TESTS_SLOWDOWN_H_

#ifndef DIVERLINK_TEST_SLOWDOWN
#define DIVERLINK_TEST_SLOWDOWN 1
#endif

namespace diverlink::testing {

inline constexpr int kSlowdown = DIVERLINK_TEST_SLOWDOWN;

}  // namespace diverlink::testing

#endif  // DIVERLINK_TESTS_SLOWDOWN_H_
