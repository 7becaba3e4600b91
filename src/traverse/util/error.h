// The project's one exception type, for bad input or configuration at an API
// edge (a file, a CLI argument). Its message always names where the problem
// is (file, and line when known), which field, and what was expected:
//
//   throw traverse::Error("calib.txt", 3, "P1", "12 numbers, got 11");
//   // what(): "calib.txt:3: P1: expected 12 numbers, got 11"
//
// A bad value in an options struct is an OptionError, which names the struct
// and its field the way library code knows them; at the command line the
// message names the flag bound to that field instead (options.h):
//
//   throw traverse::OptionError("StereoVoOptions", "prior_radius_px", "a positive radius [px], got 0");
//   // what(): "StereoVoOptions: prior_radius_px: expected a positive radius [px], got 0"
//   // ... or, while an OptionsBinder has bound the field to --prior-radius:
//   //         "--prior-radius: expected a positive radius [px], got 0"
//
// Programmer errors use TRV_CHECK (check.h) instead; expected runtime failures
// (lost track, no consensus) are reported in result structs, never thrown.
#pragma once

#include <initializer_list>
#include <stdexcept>
#include <string>
#include <vector>

namespace traverse {

class Error : public std::runtime_error {
 public:
  // `expectation` reads after the word "expected", e.g. "a positive number".
  Error(std::string file, std::string field, std::string expectation);
  Error(std::string file, int line, std::string field, std::string expectation);

  const std::string& file() const { return file_; }
  int line() const { return line_; }  // 0 when not tied to a line
  const std::string& field() const { return field_; }
  const std::string& expectation() const { return expectation_; }

 protected:
  struct Message {
    std::string text;
  };
  Error(Message message, std::string file, int line, std::string field, std::string expectation);

 private:
  std::string file_;
  int line_ = 0;
  std::string field_;
  std::string expectation_;
};

// A bad value of field `field` of the options struct `owner` (its type name,
// "StereoVoOptions"; the member's name, "prior_radius_px"). Thrown by the
// structs' Check() and by any library code that finds an option unusable.
// While an OptionsBinder that bound the field is alive (a command between
// parsing and exit), the message names its flag ("--prior-radius") instead of
// owner and field; file() is then the flag, else the owner; field() is always
// the struct field(s).
class OptionError : public Error {
 public:
  OptionError(std::string owner, std::string field, std::string expectation);
  // Several fields at fault together, e.g. a patch that does not fit the
  // image: {"width_m", "depth_m", "distance_m"} -> "--patch-width/--patch-depth/--patch-distance".
  OptionError(std::string owner, std::initializer_list<std::string> fields, std::string expectation);
  OptionError(std::string owner, std::vector<std::string> fields, std::string expectation);

  const std::string& owner() const { return owner_; }
  const std::vector<std::string>& fields() const { return fields_; }
  // The command-line flag(s) named in the message, "" when none is bound.
  const std::string& flag() const { return flag_; }

 private:
  OptionError(std::string owner, std::vector<std::string> fields, std::string expectation, std::string flag);

  std::string owner_;
  std::vector<std::string> fields_;
  std::string flag_;
};

// Exit status of every `traverse` command for bad input or configuration.
inline constexpr int kExitBadInput = 2;

namespace internal {

// Maps an options field to the command-line flag bound to it. OptionsBinder
// registers itself while it lives; OptionError asks the most recently
// registered resolvers first. Registration and lookup are thread-safe.
class OptionFlagResolver {
 public:
  // "--prior-radius", or "" when this resolver bound no such field.
  virtual std::string FlagFor(const std::string& owner, const std::string& field) const = 0;

 protected:
  ~OptionFlagResolver() = default;
};
void RegisterOptionFlagResolver(const OptionFlagResolver* resolver);
void UnregisterOptionFlagResolver(const OptionFlagResolver* resolver);

}  // namespace internal
}  // namespace traverse
