// Text for the project's HTML reports (calibration, editing).
#pragma once

#include <string>
#include <string_view>

namespace ensemble {

// `text` with & < > " ' replaced by entities: safe in element text and quoted attributes.
std::string HtmlEscape(std::string_view text);

}  // namespace ensemble
