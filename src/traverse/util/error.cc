#include "traverse/util/error.h"

#include <algorithm>
#include <mutex>
#include <utility>

namespace traverse {
namespace {

std::string Format(const std::string& file, int line, const std::string& field, const std::string& expectation) {
  std::string msg = file.empty() ? std::string("<input>") : file;
  if (line > 0) msg += ":" + std::to_string(line);
  msg += ": ";
  if (!field.empty()) msg += field + ": ";
  msg += "expected " + expectation;
  return msg;
}

std::string Join(const std::vector<std::string>& parts, const char* separator) {
  std::string out;
  for (size_t i = 0; i < parts.size(); ++i) out += (i > 0 ? separator : "") + parts[i];
  return out;
}

struct ResolverRegistry {
  std::mutex mutex;
  std::vector<const internal::OptionFlagResolver*> resolvers;  // oldest first
};

ResolverRegistry& Registry() {
  static ResolverRegistry registry;
  return registry;
}

// The flags of every field ("--a/--b"), or "" unless each one is bound.
std::string ResolveFlags(const std::string& owner, const std::vector<std::string>& fields) {
  ResolverRegistry& registry = Registry();
  const std::lock_guard<std::mutex> lock(registry.mutex);
  std::vector<std::string> flags;
  for (const std::string& field : fields) {
    std::string flag;
    for (auto it = registry.resolvers.rbegin(); it != registry.resolvers.rend() && flag.empty(); ++it) {
      flag = (*it)->FlagFor(owner, field);
    }
    if (flag.empty()) return "";
    flags.push_back(std::move(flag));
  }
  return Join(flags, "/");
}

}  // namespace

Error::Error(std::string file, std::string field, std::string expectation)
    : Error(std::move(file), 0, std::move(field), std::move(expectation)) {}

Error::Error(std::string file, int line, std::string field, std::string expectation)
    : std::runtime_error(Format(file, line, field, expectation)),
      file_(std::move(file)),
      line_(line),
      field_(std::move(field)),
      expectation_(std::move(expectation)) {}

Error::Error(Message message, std::string file, int line, std::string field, std::string expectation)
    : std::runtime_error(message.text),
      file_(std::move(file)),
      line_(line),
      field_(std::move(field)),
      expectation_(std::move(expectation)) {}

OptionError::OptionError(std::string owner, std::string field, std::string expectation)
    : OptionError(std::move(owner), std::vector<std::string>{std::move(field)}, std::move(expectation)) {}

OptionError::OptionError(std::string owner, std::initializer_list<std::string> fields, std::string expectation)
    : OptionError(std::move(owner), std::vector<std::string>(fields), std::move(expectation)) {}

OptionError::OptionError(std::string owner, std::vector<std::string> fields, std::string expectation)
    : OptionError(owner, fields, std::move(expectation), ResolveFlags(owner, fields)) {}

OptionError::OptionError(std::string owner, std::vector<std::string> fields, std::string expectation, std::string flag)
    : Error(Message{flag.empty() ? Format(owner, 0, Join(fields, "/"), expectation) : Format(flag, 0, "", expectation)},
            flag.empty() ? owner : flag, 0, Join(fields, "/"), expectation),
      owner_(std::move(owner)),
      fields_(std::move(fields)),
      flag_(std::move(flag)) {}

namespace internal {

void RegisterOptionFlagResolver(const OptionFlagResolver* resolver) {
  ResolverRegistry& registry = Registry();
  const std::lock_guard<std::mutex> lock(registry.mutex);
  registry.resolvers.push_back(resolver);
}

void UnregisterOptionFlagResolver(const OptionFlagResolver* resolver) {
  ResolverRegistry& registry = Registry();
  const std::lock_guard<std::mutex> lock(registry.mutex);
  registry.resolvers.erase(std::remove(registry.resolvers.begin(), registry.resolvers.end(), resolver),
                           registry.resolvers.end());
}

}  // namespace internal
}  // namespace traverse
