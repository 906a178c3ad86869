// Product bugs found by the tests, disabled until fixed (each test states the expected
// behaviour; remove DISABLED_ with the fix).
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/core/printable.h"
#include "server/core/sample_validation.h"

namespace uwb {
namespace {

using ::testing::HasSubstr;

// DeviceIdProblem (server/core/sample_validation.cc) shortens a too-long id to 64 bytes and
// then pops bytes until the prefix IsValidUtf8, to never cut a character. A byte that is not
// UTF-8 anywhere in the prefix makes it pop back past that byte: "\xFF" + 70 x 'a' is shown as
// '...' (nothing of the id), and 60 x 'a' + "\xFF" + 10 x 'b' hides the \xFF. Only a character
// cut at the end should be dropped; bad bytes are shown escaped, as for short ids.
TEST(KnownBugsTest, DISABLED_TooLongIdWithAnInvalidByteIsShownEscapedNotDropped) {
  const std::optional<std::string> leading = DeviceIdProblem("\xFF" + std::string(70, 'a'));
  ASSERT_TRUE(leading.has_value());
  EXPECT_THAT(*leading, HasSubstr("'\\xFF" + std::string(63, 'a') + "...'")) << *leading;

  const std::optional<std::string> inner =
      DeviceIdProblem(std::string(60, 'a') + "\xFF" + std::string(10, 'b'));
  ASSERT_TRUE(inner.has_value());
  EXPECT_THAT(*inner, HasSubstr("\\xFFbbb...'")) << *inner;
  EXPECT_TRUE(IsValidUtf8(*inner));
}

}  // namespace
}  // namespace uwb
