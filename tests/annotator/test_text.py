"""Text from the dataset and the address is escaped for Markdown and HTML, so the pages show it as written."""

from __future__ import annotations

import pytest

from choreo.annotator.text import plain, plain_code, plain_html

WJ = "\u2060"  # the word joiner that keeps remark-emoji from reading a shortcode


@pytest.mark.parametrize(
    "text, escaped",
    [
        ("Ana Ruiz", "Ana Ruiz"),
        ("**Eve** [link](http://evil)", r"\*\*Eve\*\* \[link\](http\://evil)"),
        ("_Eve_", r"\_Eve\_"),
        ("DANCE_W_demo-waltz_Bea", "DANCE_W_demo-waltz_Bea"),  # an '_' inside a word is never emphasis
        ("'song.wav': not an audio file (it begins)", "'song.wav': not an audio file (it begins)"),
        ("<b>x</b> &amp;", r"\<b\>x\</b\> \&amp;"),
        ("$x$ ~~s~~ a|b `c`", r"\$x\$ \~\~s\~\~ a\|b \`c\`"),
        ("www.evil.com eve@evil.org", r"www\.evil.com eve\@evil.org"),
        (":red[x]", r"\:red\[x\]"),
        (":smile:", rf"\:{WJ}smile:"),
        ("a\\b", r"a\\b"),
        ("# head\n- item\n12. item\n> quote", "\\# head\n\\- item\n12\\. item\n\\> quote"),
        (3, "3"),
    ],
)
def test_plain_escapes_what_markdown_would_read(text, escaped):
    assert plain(text) == escaped


def test_plain_code_fences_past_the_backticks_it_holds():
    assert plain_code("choreo features /data/my ds") == "`choreo features /data/my ds`"
    assert plain_code("a `b` c") == "``a `b` c``"
    assert plain_code("`x") == "`` `x ``"


def test_plain_html_escapes_tags_and_quotes():
    assert plain_html("<a href='x'>Eve</a> & co") == "&lt;a href=&#x27;x&#x27;&gt;Eve&lt;/a&gt; &amp; co"
