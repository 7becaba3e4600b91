// Binds options structs to the command line in one place, so the help text,
// config files (CLI11's --config, TOML/INI) and the settings recorded in each
// stage's summary JSON cannot drift apart.
//
// The convention, for every options struct:
//
//   struct EvalOptions {
//     enum class Alignment { kStart, kSe3 };
//     Alignment alignment = Alignment::kStart;
//     // Timestamp association tolerance, in seconds (> 0).
//     double max_time_diff = 0.01;
//
//     void Bind(OptionsBinder& b) {
//       OptionsBinder::Scope scope(b, "EvalOptions");       // 1. the struct's type name, first
//       b.Add("max-time-diff", &max_time_diff, "max_time_diff", "association tolerance [s]");
//       b.AddEnum("align", &alignment, "alignment", kAlignmentNames, "alignment before measuring");
//     }                                                     // 2. flag, variable, field name, help
//     void Check() const {                                  // 3. names the field, never the flag
//       if (!(max_time_diff > 0)) throw OptionError("EvalOptions", "max_time_diff", "a positive tolerance [s]");
//     }
//   };
//
//   CLI::App app; OptionsBinder binder(&app); options.Bind(binder);
//   ... app.parse(...); options.Check(); summary["settings"] = binder.Settings();
//
// Library code names struct fields; the command line names flags. The
// binder is the map between them: while it lives it is registered with
// OptionError (error.h), so an OptionError for a field it bound, thrown
// anywhere during the command (in Check() or deep in an algorithm), already
// reads "--max-time-diff: expected ..." and the command's one catch block
// prints it as is (exit status 2). A command needs no translation code;
// FlagFor() gives the map explicitly. Without a live binder (library use,
// unit tests) the message reads "EvalOptions: max_time_diff: expected ...".
//
// - Nested structs: a member struct's Bind opens its own Scope; the parent
//   calls it inside its own. A parent that binds a member's field by hand
//   opens a Scope for the member's type around that Add.
// - A type bound twice (two MatchOptions members): give the second its flags
//   with a Prefix ("loop-" -> --loop-match-ratio). An error in a field bound
//   twice names the flag(s) given on the command line, else all of them
//   ("--match-ratio or --loop-match-ratio").
// - Enums are parsed once, by the binder (AddEnum): the help lists the names,
//   a wrong name is a command-line error, Settings() records the name.
//   EnumName() names a value for JSON and logs, ParseEnum() parses a name
//   outside the CLI (throwing OptionError naming the field).
// - The old form, Add(flag, variable, help) outside any Scope, still works
//   (its checks throw Error("--flag", "", ...)); it binds no field name.
#pragma once

#include <CLI/CLI.hpp>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "traverse/util/check.h"
#include "traverse/util/error.h"

namespace traverse {

// ---------------------------------------------------------------------------
// Enum names

// Names of an enum's values, in the order the help lists them:
//   const EnumNames<Method> kMethodNames = {{"stereo", Method::kStereo}, {"mono", Method::kMono}};
template <typename E>
using EnumNames = std::vector<std::pair<std::string, E>>;

// The name of `value`; a value without a name (a cast from a bad integer)
// reads as its number in angle brackets, "<7>".
template <typename E>
std::string EnumName(E value, const EnumNames<E>& names) {
  for (const auto& [name, v] : names) {
    if (v == value) return name;
  }
  return "<" + std::to_string(static_cast<long long>(value)) + ">";
}

// True when `value` has a name in `names`.
template <typename E>
bool HasEnumName(E value, const EnumNames<E>& names) {
  for (const auto& entry : names) {
    if (entry.second == value) return true;
  }
  return false;
}

// "stereo, mono, deadreckoning" (with separator ", ").
template <typename E>
std::string EnumChoices(const EnumNames<E>& names, std::string_view separator = ", ") {
  std::string out;
  for (size_t i = 0; i < names.size(); ++i) out += (i > 0 ? std::string(separator) : "") + names[i].first;
  return out;
}

// The value named `text` (ASCII case-insensitive), or std::nullopt.
template <typename E>
std::optional<E> FindEnum(std::string_view text, const EnumNames<E>& names) {
  for (const auto& [name, v] : names) {
    if (name.size() != text.size()) continue;
    bool same = true;
    for (size_t i = 0; i < name.size() && same; ++i) {
      same = std::tolower(static_cast<unsigned char>(name[i])) == std::tolower(static_cast<unsigned char>(text[i]));
    }
    if (same) return v;
  }
  return std::nullopt;
}

// The value named `text`; throws OptionError(owner, field, "one of ...; got '...'").
template <typename E>
E ParseEnum(std::string_view text, const EnumNames<E>& names, const std::string& owner, const std::string& field) {
  if (const std::optional<E> v = FindEnum(text, names)) return *v;
  throw OptionError(owner, field, "one of " + EnumChoices(names) + "; got '" + std::string(text) + "'");
}

namespace internal {

template <typename T>
struct OptionElement {
  using type = T;
};
template <typename T>
struct OptionElement<std::vector<T>> {
  using type = T;
};

// "expected a finite number, got 'nan'" for nan, inf and the like.
inline CLI::Validator FiniteNumber() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        if (end != text.c_str() && !std::isfinite(v)) return "expected a finite number, got '" + text + "'";
        return "";
      },
      "", "finite");
}

// "expected a whole number >= 0, got '-1'" before it is wrapped around.
inline CLI::Validator NonNegativeInteger() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        const size_t start = text.find_first_not_of(" \t");
        if (start != std::string::npos && text[start] == '-') return "expected a whole number >= 0, got '" + text + "'";
        return "";
      },
      "", "unsigned");
}

}  // namespace internal

// ---------------------------------------------------------------------------
// The binder

class OptionsBinder : private internal::OptionFlagResolver {
 public:
  explicit OptionsBinder(CLI::App* app, std::string group = "Options") : app_(app), group_(std::move(group)) {
    internal::RegisterOptionFlagResolver(this);
  }
  ~OptionsBinder() { internal::UnregisterOptionFlagResolver(this); }
  OptionsBinder(const OptionsBinder&) = delete;
  OptionsBinder& operator=(const OptionsBinder&) = delete;

  // The options struct whose fields the Adds in this scope bind, named by
  // its type ("StereoVoOptions"). Open one at the top of every Bind.
  class Scope {
   public:
    Scope(OptionsBinder& binder, std::string owner) : binder_(binder) { binder_.owners_.push_back(std::move(owner)); }
    ~Scope() { binder_.owners_.pop_back(); }
    Scope(const Scope&) = delete;
    Scope& operator=(const Scope&) = delete;

   private:
    OptionsBinder& binder_;
  };

  // Prepends `prefix` to the flags of the Adds in this scope (and to their
  // keys in Settings()), to bind a second member of the same type.
  class Prefix {
   public:
    Prefix(OptionsBinder& binder, const std::string& prefix) : binder_(binder), saved_(binder.prefix_) {
      binder_.prefix_ += prefix;
    }
    ~Prefix() { binder_.prefix_ = saved_; }
    Prefix(const Prefix&) = delete;
    Prefix& operator=(const Prefix&) = delete;

   private:
    OptionsBinder& binder_;
    std::string saved_;
  };

  // Adds `--name` bound to *value, which is field `field` of the struct of
  // the innermost Scope; the current value is shown as default.
  template <typename T>
  CLI::Option* Add(const std::string& name, T* value, std::string field, const std::string& help) {
    CLI::Option* opt = Add(name, value, help);
    Remember(opt, std::move(field));
    return opt;
  }

  // Adds a boolean `--name` flag bound to field `field` (see Add).
  CLI::Option* AddFlag(const std::string& name, bool* value, std::string field, const std::string& help) {
    CLI::Option* opt = AddFlag(name, value, help);
    Remember(opt, std::move(field));
    return opt;
  }

  // Adds `--name` taking one of the names in `names` (case-insensitive),
  // bound to the enum *value, field `field` (see Add). The help lists the
  // names; any other text (a number too) is a command-line error naming the
  // flag; Settings() records the name.
  template <typename E>
  CLI::Option* AddEnum(const std::string& name, E* value, std::string field, EnumNames<E> names,
                       const std::string& help) {
    static_assert(std::is_enum_v<E>, "AddEnum binds an enum");
    auto table = std::make_shared<const EnumNames<E>>(std::move(names));
    CLI::Option* opt = app_->add_option("--" + prefix_ + name, *value, help)
                           ->transform(CLI::Validator(
                               [table](std::string& text) -> std::string {
                                 const std::optional<E> v = FindEnum(text, *table);
                                 if (!v) return "expected one of " + EnumChoices(*table) + ", got '" + text + "'";
                                 text = std::to_string(static_cast<std::underlying_type_t<E>>(*v));
                                 return "";
                               },
                               "", "enum"))
                           ->type_name(EnumChoices(*table, "|"))
                           ->default_str(EnumName(*value, *table))
                           ->group(group_);
    settings_.emplace_back(prefix_ + name, [value, table]() { return nlohmann::json(EnumName(*value, *table)); });
    Remember(opt, std::move(field));
    return opt;
  }

  // The old form: `--name` bound to *value, without a field name (its
  // errors name the flag themselves). Kept until every struct has a Scope.
  template <typename T>
  CLI::Option* Add(const std::string& name, T* value, const std::string& help) {
    CLI::Option* opt = app_->add_option("--" + prefix_ + name, *value, help)->capture_default_str()->group(group_);
    // What the parser would accept but no option means: "nan" or "inf" for
    // a real number, a negative number wrapped into an unsigned one.
    using Element = typename internal::OptionElement<T>::type;
    if constexpr (std::is_floating_point_v<Element>) opt->check(internal::FiniteNumber());
    if constexpr (std::is_integral_v<Element> && std::is_unsigned_v<Element> && !std::is_same_v<Element, bool>) {
      opt->check(internal::NonNegativeInteger());
    }
    settings_.emplace_back(prefix_ + name, [value]() { return nlohmann::json(*value); });
    return opt;
  }

  // The old form of a boolean `--name` flag.
  CLI::Option* AddFlag(const std::string& name, bool* value, const std::string& help) {
    CLI::Option* opt = app_->add_flag("--" + prefix_ + name, *value, help)->group(group_);
    settings_.emplace_back(prefix_ + name, [value]() { return nlohmann::json(*value); });
    return opt;
  }

  // Every bound option's current value, keyed by option name.
  nlohmann::json Settings() const {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& [name, get] : settings_) out[name] = get();
    return out;
  }

  // The flag bound to field `field` of the options struct `owner`
  // ("--prior-radius"), "" if none. A field bound more than once (a type
  // bound twice): the flags given on the command line, else all of them,
  // joined by " or ".
  std::string FlagFor(const std::string& owner, const std::string& field) const override {
    std::vector<const Binding*> all, given;
    for (const Binding& b : bindings_) {
      if (b.owner != owner || b.field != field) continue;
      all.push_back(&b);
      if (b.option->count() > 0) given.push_back(&b);
    }
    const std::vector<const Binding*>& chosen = given.empty() ? all : given;
    std::string out;
    for (size_t i = 0; i < chosen.size(); ++i) out += (i > 0 ? " or " : "") + chosen[i]->option->get_name();
    return out;
  }

  CLI::App* app() { return app_; }

 private:
  struct Binding {
    std::string owner;
    std::string field;
    const CLI::Option* option;
  };

  void Remember(const CLI::Option* option, std::string field) {
    TRV_CHECK(!owners_.empty()) << "OptionsBinder: " << option->get_name() << " names field '" << field
                                << "' outside any OptionsBinder::Scope";
    bindings_.push_back(Binding{owners_.back(), std::move(field), option});
  }

  CLI::App* app_;
  std::string group_;
  std::string prefix_;
  std::vector<std::string> owners_;  // the open Scopes, innermost last
  std::vector<Binding> bindings_;
  std::vector<std::pair<std::string, std::function<nlohmann::json()>>> settings_;
};

}  // namespace traverse
