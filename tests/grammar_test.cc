// SPDX-License-Identifier: Apache-2.0
//
// Grammar files: the shipped ones load, and every malformed file is refused
// with the file, line and column of the fault.

#include "fsm/grammar.h"

#include <string>

#include "fsm/builtin_grammars.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace diverlink::fsm {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::StartsWith;

TEST(GrammarTest, ShippedGrammarFilesLoadAndMatchTheBuiltins) {
  EXPECT_THAT(BuiltinGrammarNames(), ElementsAre("default", "menu"));
  for (const std::string name : {"default", "menu"}) {
    const std::string path = std::string(DIVERLINK_SOURCE_DIR) +
                             "/config/grammar/" + name + ".textproto";
    auto file = Grammar::LoadFile(path);
    ASSERT_TRUE(file.ok()) << file.status();
    auto builtin = LoadBuiltinGrammar(name);
    ASSERT_TRUE(builtin.ok()) << builtin.status();
    EXPECT_EQ((*file)->name(), name);
    EXPECT_EQ((*file)->token_count(), (*builtin)->token_count());
    EXPECT_EQ((*file)->state_count(), (*builtin)->state_count());
  }
}

TEST(GrammarTest, DefaultGrammarMapsEveryPairOfTheSpec) {
  auto g = LoadBuiltinGrammar("default");
  ASSERT_TRUE(g.ok());
  auto name = [&](Gesture l, Gesture r) {
    int t = (*g)->TokenFor({l, r});
    return t == Grammar::kNone ? std::string("-") : (*g)->token(t).name;
  };
  EXPECT_EQ(name(Gesture::kZero, Gesture::kZero), "STOP");
  EXPECT_EQ(name(Gesture::kPic, Gesture::kZero), "CONTD");
  EXPECT_EQ(name(Gesture::kFive, Gesture::kOne), "FOLLOW");
  EXPECT_EQ(name(Gesture::kRight, Gesture::kRight), "UP");
  EXPECT_EQ(name(Gesture::kOk, Gesture::kPic), "DEFAULT");
  EXPECT_EQ(name(Gesture::kPic, Gesture::kOk), "AND");
  EXPECT_EQ(name(Gesture::kOk, Gesture::kOk), "GO");
  EXPECT_EQ(name(Gesture::kThree, Gesture::kThree), "-");
  int num4 = (*g)->TokenFor({Gesture::kOk, Gesture::kFour});
  EXPECT_EQ((*g)->token(num4).name, "NUM");
  EXPECT_EQ((*g)->token(num4).value, 4);
  int param2 = (*g)->TokenFor({Gesture::kTwo, Gesture::kPic});
  EXPECT_EQ((*g)->token(param2).name, "PARAM");
  EXPECT_EQ((*g)->token(param2).value, 2);
}

TEST(GrammarTest, UnknownBuiltinIsNotFound) {
  EXPECT_EQ(LoadBuiltinGrammar("nope").status().code(),
            absl::StatusCode::kNotFound);
}

TEST(GrammarTest, MissingFileIsNotFoundAndNamesThePath) {
  auto g = Grammar::LoadFile("/nonexistent/g.textproto");
  EXPECT_EQ(g.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(g.status().message()),
              HasSubstr("/nonexistent/g.textproto"));
}

struct BadGrammar {
  const char* what;
  const char* text;
  const char* error;  // expected prefix "g.textproto:line:col: ..."
  const char* detail;
};

void PrintTo(const BadGrammar& bad, std::ostream* os) { *os << bad.what; }

class MalformedGrammarTest : public ::testing::TestWithParam<BadGrammar> {};

TEST_P(MalformedGrammarTest, IsRefusedWithLineAndColumn) {
  const BadGrammar& bad = GetParam();
  auto g = Grammar::Parse(bad.text, "g.textproto");
  ASSERT_FALSE(g.ok()) << bad.what;
  EXPECT_EQ(g.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(g.status().message()), StartsWith(bad.error))
      << g.status();
  EXPECT_THAT(std::string(g.status().message()), HasSubstr(bad.detail))
      << g.status();
}

constexpr char kHeader[] = "name: \"g\"\nstart: \"S\"\n";

INSTANTIATE_TEST_SUITE_P(
    Faults, MalformedGrammarTest,
    ::testing::Values(
        BadGrammar{"syntax", "name: \"g\"\nstart \"S\"\n",
                   "g.textproto:2:7:", "Expected"},
        BadGrammar{"unknown field", "name: \"g\"\nbogus: 1\n",
                   "g.textproto:2:6:", "bogus"},
        BadGrammar{"unknown gesture",
                   "name: \"g\"\ntoken { name: \"A\" left: FIST right: OK }\n",
                   "g.textproto:2:30:", "FIST"},
        // Found by fuzz_grammar: an enum given as a number out of range
        // indexed past the pair table.
        BadGrammar{"gesture number out of range",
                   "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: 16 "
                   "right: OK }\nstate { name: \"S\" }\n",
                   "g.textproto:3:", "left gesture 16 is not one of"},
        BadGrammar{"duplicate pair",
                   "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: OK "
                   "right: OK }\n"
                   "token { name: \"B\" left: OK right: OK }\n"
                   "state { name: \"S\" }\n",
                   "g.textproto:4:", "already shows token \"A\""},
        BadGrammar{
            "unknown token in transition",
            "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: OK right: OK "
            "}\n"
            "state {\n  name: \"S\"\n  on { token: \"B\" to: \"S\" }\n}\n",
            "g.textproto:6:8:", "unknown token \"B\""},
        BadGrammar{
            "unknown next state",
            "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: OK right: OK "
            "}\n"
            "state {\n  name: \"S\"\n  on { token: \"A\" to: \"T\" }\n}\n",
            "g.textproto:6:", "unknown next state \"T\""},
        BadGrammar{"missing start state",
                   "name: \"g\"\nstart: \"X\"\ntoken { name: \"A\" left: OK "
                   "right: OK }\n"
                   "state { name: \"S\" }\n",
                   "g.textproto:2:1:", "start state \"X\""},
        BadGrammar{"duration on a token without value",
                   "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: OK "
                   "right: OK }\n"
                   "state {\n  name: \"S\"\n  on { token: \"A\" to: \"S\" "
                   "effects: SET_DURATION }\n}\n",
                   "g.textproto:6:", "carries no value"},
        BadGrammar{"emit with a next state",
                   "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: OK "
                   "right: OK }\n"
                   "state { name: \"S\" }\nstate { name: \"T\" }\n"
                   "state {\n  name: \"U\"\n  on { token: \"A\" to: \"T\" "
                   "effects: EMIT }\n}\n",
                   "g.textproto:8:", "returns to the start state"},
        BadGrammar{"two transitions on one token",
                   "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: OK "
                   "right: OK }\n"
                   "state {\n  name: \"S\"\n  on { token: \"A\" to: \"S\" }\n"
                   "  on { token: \"A\" to: \"S\" }\n}\n",
                   "g.textproto:7:", "two transitions on \"A\""},
        BadGrammar{"duplicate state",
                   "name: \"g\"\nstart: \"S\"\ntoken { name: \"A\" left: OK "
                   "right: OK }\n"
                   "state { name: \"S\" }\nstate { name: \"S\" }\n",
                   "g.textproto:5:", "defined twice"},
        BadGrammar{"mixed valued and plain pairs of one name",
                   "name: \"g\"\nstart: \"S\"\ntoken { name: \"N\" left: OK "
                   "right: OK }\n"
                   "token { name: \"N\" left: OK right: ONE value: 1 }\n"
                   "state { name: \"S\" }\n",
                   "g.textproto:4:", "either every pair"},
        BadGrammar{"no name", "start: \"S\"\n", "g.textproto",
                   "grammar needs a name"},
        BadGrammar{"no tokens", kHeader, "g.textproto", "defines no token"},
        // 3e9 was cast to a negative int: durations came out negative.
        BadGrammar{"duration unit beyond an hour",
                   "name: \"g\"\nduration_unit_seconds: 3000000000\n",
                   "g.textproto:2:",
                   "duration_unit_seconds must be at most 3600 seconds"}),
    [](const ::testing::TestParamInfo<BadGrammar>& param_info) {
      std::string name = param_info.param.what;
      for (char& c : name) {
        if (!isalnum(static_cast<unsigned char>(c))) c = '_';
      }
      return name;
    });

}  // namespace
}  // namespace diverlink::fsm
