// SPDX-License-Identifier: Apache-2.0
//
// The test harness's temp folders are removed when the program that made
// them exits, files and all (the suites would otherwise leave thousands in
// /tmp), and not before.

#include "tests/server_process.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

#include "absl/strings/match.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace diverlink::testing {
namespace {

constexpr std::string_view kMadeFolder = "made folder: ";
constexpr char kHelperFilter[] =
    "--gtest_filter=TempDirTest.MakesAFolderWithAFileAndNamesIt";

// Run by the test below in a child process of this binary; on its own it
// only checks that the folder is there while the program runs.
TEST(TempDirTest, MakesAFolderWithAFileAndNamesIt) {
  const std::string dir = MakeTempDir();
  ASSERT_FALSE(dir.empty());
  std::ofstream(dir + "/log") << "kept until exit\n";
  EXPECT_TRUE(std::filesystem::exists(dir + "/log"));
  std::printf("%s%s\n", kMadeFolder.data(), dir.c_str());
}

TEST(TempDirTest, IsRemovedWhenTheProgramExits) {
  const ExitResult run =
      RunToExit(std::filesystem::read_symlink("/proc/self/exe"),
                {kHelperFilter}, absl::Seconds(60));
  ASSERT_EQ(run.exit_code, 0) << run.log;
  const size_t at = run.log.find(kMadeFolder);
  ASSERT_NE(at, std::string::npos) << run.log;
  const size_t start = at + kMadeFolder.size();
  const std::string dir = run.log.substr(start, run.log.find('\n', at) - start);
  ASSERT_TRUE(absl::StartsWith(dir, "/")) << run.log;
  EXPECT_FALSE(std::filesystem::exists(dir)) << dir;
}

}  // namespace
}  // namespace diverlink::testing
