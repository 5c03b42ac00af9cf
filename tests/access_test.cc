// SPDX-License-Identifier: Apache-2.0
//
// The access policy alone: a token names exactly its credential (not a
// prefix, not a longer string, not another case), bad access files are
// refused naming the credential and never the token, and the rules for
// each role on own and other sessions.

#include "server/access.h"

#include <sys/stat.h>

#include <fstream>

#include "gmock/gmock.h"
#include "google/protobuf/text_format.h"
#include "gtest/gtest.h"
#include "tests/server_process.h"

namespace diverlink::server {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

AccessFile Parse(const std::string& text) {
  AccessFile file;
  EXPECT_TRUE(google::protobuf::TextFormat::ParseFromString(text, &file));
  return file;
}

const char kTwo[] = R"(
credential { identity: "p" role: PILOT token: "0123456789abcdef" robots: "aqua-1" }
credential { identity: "c" role: CONSOLE token: "fedcba9876543210" }
)";

TEST(AccessPolicyTest, ATokenNamesExactlyItsCredential) {
  auto policy = AccessPolicy::FromProto(Parse(kTwo), "test");
  ASSERT_TRUE(policy.ok()) << policy.status();
  auto pilot = (*policy)->Authenticate("Bearer 0123456789abcdef");
  ASSERT_TRUE(pilot.ok());
  EXPECT_EQ((*pilot)->identity, "p");
  EXPECT_EQ((*(*policy)->Authenticate("Bearer fedcba9876543210"))->identity,
            "c");
  for (const char* wrong :
       {"", "Bearer ", "Bearer 0123456789abcde", "Bearer 0123456789abcdef0",
        "Bearer 0123456789ABCDEF", "bearer 0123456789abcdef",
        "0123456789abcdef", "Basic 0123456789abcdef"}) {
    const absl::Status s = (*policy)->Authenticate(wrong).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kUnauthenticated) << wrong;
    EXPECT_THAT(std::string(s.message()), Not(HasSubstr("0123456789")));
  }
}

TEST(AccessPolicyTest, BadFilesAreRefusedNamingTheCredentialNotTheToken) {
  struct Case {
    const char* text;
    const char* message;
  };
  for (const Case& c : {
           Case{"", "names no credential"},
           Case{"credential { role: ADMIN token: \"0123456789abcdef\" }",
                "credential 1: needs an identity"},
           Case{"credential { identity: \"a\" token: \"0123456789abcdef\" }",
                "needs a role"},
           Case{"credential { identity: \"a\" role: ADMIN token: \"short\" }",
                "at least 16"},
           Case{"credential { identity: \"a\" role: PILOT token: "
                "\"0123456789abcdef\" }",
                "robots it may stream for"},
           Case{"credential { identity: \"a\" role: PILOT token: "
                "\"0123456789abcdef\" robots: \"*\" may_operate: true }",
                "may_operate is for consoles"},
           Case{"credential { identity: \"a\" role: ADMIN token: "
                "\"0123456789abcdef\" } credential { identity: \"a\" role: "
                "ADMIN token: \"fedcba9876543210\" }",
                "credential 2 (\"a\"): identity used twice"},
           Case{"credential { identity: \"a\" role: ADMIN token: "
                "\"0123456789abcdef\" } credential { identity: \"b\" role: "
                "ADMIN token: \"0123456789abcdef\" }",
                "credential 2 (\"b\"): token used by another"},
       }) {
    const absl::Status s =
        AccessPolicy::FromProto(Parse(c.text), "access.textproto").status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.text;
    EXPECT_THAT(std::string(s.message()), HasSubstr("access.textproto: "));
    EXPECT_THAT(std::string(s.message()), HasSubstr(c.message));
    EXPECT_THAT(std::string(s.message()), Not(HasSubstr("0123456789")));
  }
}

TEST(AccessPolicyTest, AFileOthersMayReadIsRefused) {
  const std::string path = diverlink::testing::MakeTempDir() + "/access";
  std::ofstream(path) << kTwo;
  ASSERT_EQ(chmod(path.c_str(), 0640), 0);
  EXPECT_EQ(AccessPolicy::FromFile(path).status().code(),
            absl::StatusCode::kPermissionDenied);
  ASSERT_EQ(chmod(path.c_str(), 0600), 0);
  auto policy = AccessPolicy::FromFile(path);
  ASSERT_TRUE(policy.ok()) << policy.status();
  EXPECT_EQ((*policy)->size(), 2u);
  EXPECT_EQ(AccessPolicy::FromFile(path + ".missing").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(AuthorizeTest, EachRoleOnItsOwnAndOthersSessions) {
  Caller pilot{"p", Credential::PILOT, {"aqua-1"}, false};
  Caller console{"c", Credential::CONSOLE, {"aqua-1"}, false};
  Caller operator_console{"o", Credential::CONSOLE, {}, true};
  Caller admin{"a", Credential::ADMIN, {}, false};
  const SessionTarget mine{"aqua-1", "p"};
  const SessionTarget other_robot{"aqua-2", "q"};
  const SessionTarget fresh{"aqua-1", ""};
  auto ok = [](const Caller& c, Action a, const SessionTarget& t) {
    return Authorize(c, a, t).ok();
  };
  EXPECT_TRUE(ok(pilot, Action::kStream, fresh));
  EXPECT_TRUE(ok(pilot, Action::kStream, mine));
  EXPECT_FALSE(ok(pilot, Action::kStream, {"aqua-1", "q"}));
  EXPECT_FALSE(ok(pilot, Action::kStream, {"aqua-2", ""}));
  EXPECT_TRUE(ok(pilot, Action::kRead, mine));
  EXPECT_TRUE(ok(pilot, Action::kClose, mine));
  EXPECT_FALSE(ok(pilot, Action::kRead, other_robot));
  EXPECT_FALSE(ok(pilot, Action::kOperate, mine));
  EXPECT_FALSE(ok(pilot, Action::kList, fresh));
  EXPECT_TRUE(ok(pilot, Action::kAnalyze, {"", ""}));

  EXPECT_TRUE(ok(console, Action::kList, {"", ""}));
  EXPECT_TRUE(ok(console, Action::kRead, mine));
  EXPECT_FALSE(ok(console, Action::kRead, other_robot));
  EXPECT_FALSE(ok(console, Action::kOperate, mine));
  EXPECT_FALSE(ok(console, Action::kStream, fresh));
  EXPECT_TRUE(ok(operator_console, Action::kOperate, other_robot));
  EXPECT_TRUE(ok(operator_console, Action::kClose, other_robot));
  EXPECT_FALSE(ok(operator_console, Action::kAnalyze, {"", ""}));

  for (Action a : {Action::kStream, Action::kAnalyze, Action::kList,
                   Action::kRead, Action::kOperate, Action::kClose}) {
    EXPECT_TRUE(ok(admin, a, other_robot));
  }
  const absl::Status denied = Authorize(pilot, Action::kStream, other_robot);
  EXPECT_EQ(denied.code(), absl::StatusCode::kPermissionDenied);
  EXPECT_THAT(std::string(denied.message()), HasSubstr("\"p\""));
}

}  // namespace
}  // namespace diverlink::server
