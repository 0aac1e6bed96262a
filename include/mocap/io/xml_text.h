// The five predefined XML entities, both ways: for the SVG plots and the QTM
// RT parameters (mocap/io/qtm.h).
#pragma once

#include <string>

namespace mocap {

// & < > " ' as &amp; &lt; &gt; &quot; &apos;.
std::string XmlEscape(const std::string& text);
// The reverse; any other '&' is kept as it is.
std::string XmlUnescape(const std::string& text);

}  // namespace mocap
