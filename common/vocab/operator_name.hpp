#pragma once
// Who commands: the form of an operator's name (OperatorCommand.operator_name), shared by the
// clients that fill it (lmtctl --operator, lmt-web's token file) and the owners that log it.
#include <algorithm>
#include <cctype>
#include <string_view>

namespace lmt {

/// 1 to 64 characters of A-Z a-z 0-9 . _ @ -.
inline bool valid_operator_name(std::string_view n) {
  return !n.empty() && n.size() <= 64 && std::all_of(n.begin(), n.end(), [](char ch) {
    return std::isalnum(static_cast<unsigned char>(ch)) != 0 || ch == '.' || ch == '_' || ch == '@' || ch == '-';
  });
}

}  // namespace lmt
