#include "traverse/io/json_file.h"

#include <gtest/gtest.h>

#include "test_support.h"

namespace traverse {
namespace {

using testing::ErrorMessage;

TEST(JsonFileTest, NumbersBeyondTheirRangeAreTheReadersError) {
  EXPECT_EQ(ErrorMessage([] { ParseJson("{\"a\": 1e400}", "m.json"); }),
            "m.json:1: a: expected a number within the range of a double, got 1e400");
  EXPECT_EQ(ErrorMessage([] { ParseJson("[0, -1e309]", "m.json"); }),
            "m.json:1: [1]: expected a number within the range of a double, got -1e309");
  // The field path through objects and arrays, keys with escapes and
  // numbers inside strings passed over.
  EXPECT_EQ(ErrorMessage([] {
              ParseJson("{\"name\": \"9e999 \\\" [\",\n \"cameras\": [{\"fx\": 1}, {\"w\": 2,\n \"fx\": 1E+999}]}",
                        "m.json");
            }),
            "m.json:3: cameras[1].fx: expected a number within the range of a double, got 1E+999");
  EXPECT_DOUBLE_EQ(ParseJson("[1e-400]", "m.json")[0].get<double>(), 0.0);  // underflow is a number, zero
  const nlohmann::json j = ParseJson(R"({"big": 9223372036854775808, "huge": 18446744073709551616, "ok": -9223372036854775808})",
                                     "m.json");
  const JsonReader r(&j, "m.json", "");
  EXPECT_EQ(ErrorMessage([&] { r.Int("big"); }), "m.json: big: expected an integer within 64-bit range, got 9223372036854775808");
  EXPECT_EQ(ErrorMessage([&] { r.Int("huge"); }), "m.json: huge: expected an integer");
  EXPECT_EQ(r.Int("ok"), std::numeric_limits<int64_t>::min());
}

TEST(JsonFileTest, NestingIsBoundedAtEveryDepth) {
  const auto nested = [](int depth) { return std::string(depth, '[') + std::string(depth, ']'); };
  EXPECT_NO_THROW(ParseJson(nested(kMaxJsonDepth), "m.json"));
  EXPECT_EQ(ErrorMessage([&] { ParseJson(nested(kMaxJsonDepth + 1), "m.json"); }),
            "m.json:1: [0][0][0][0][0][0]...: expected JSON nested at most 100 levels deep");
  // Far deeper than any stack: refused, never copied or printed.
  EXPECT_EQ(ErrorMessage([&] { ParseJson("{\"a\": 1,\n\"metadata\": " + nested(1000000) + "}", "m.json"); }),
            "m.json:2: metadata[0][0][0][0][0]...: expected JSON nested at most 100 levels deep");
  std::string objects;
  for (int i = 0; i < 300000; ++i) objects += "{\"a\":";
  EXPECT_NE(ErrorMessage([&] { ParseJson(objects, "m.json"); }).find("m.json:"), std::string::npos);
}

}  // namespace
}  // namespace traverse
