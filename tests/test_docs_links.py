"""README.md and docs/: every relative link (file, folder, #anchor) resolves inside the
repository, and nothing points at material that does not ship with it."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def _anchors(md: Path) -> set[str]:
    """GitHub's heading anchors of a markdown page (duplicates get -1, -2, ...)."""
    out, seen, fence = set(), {}, False
    for line in md.read_text().splitlines():
        if line.startswith("```"):
            fence = not fence
        m = None if fence else re.match(r"^(#{1,6})\s+(.*)$", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", re.sub(r"[`*_]", "", m.group(2).strip().lower())).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def _links(md: Path) -> list[str]:
    text = re.sub(r"```.*?```", "", md.read_text(), flags=re.S)  # commands in code blocks are not links
    return [t for t in LINK.findall(text) if not re.match(r"^[a-z]+://|^mailto:", t)]


def test_every_relative_link_resolves():
    broken = []
    for md in PAGES:
        for target in _links(md):
            path, _, anchor = target.partition("#")
            dest = (md.parent / path).resolve() if path else md
            if not dest.exists() or ROOT not in (dest, *dest.parents):
                broken.append(f"{md.relative_to(ROOT)}: {target}")
            elif anchor and (dest.suffix != ".md" or anchor not in _anchors(dest)):
                broken.append(f"{md.relative_to(ROOT)}: {target} (no such heading)")
    assert broken == []


def test_nothing_points_outside_the_repository():
    """Facts cite public sources (the paper, the Ravens repository's files) or pages in docs/."""
    offenders = [str(p.relative_to(ROOT)) for p in [*PAGES, *sorted((ROOT / "lerobot_transporter").rglob("*.py"))]
                 if re.search(r"\.\./shared|shared/reference|facts §", p.read_text())]
    assert offenders == []
