"""``tirecav report``'s HTML page (issue 13): self-contained, every table and figure."""

import base64
from html.parser import HTMLParser

from tirecav_ros.cli.cmd_report import write_html
from tirecav_ros.cli.common import pyplot


class Page(HTMLParser):
    """Collect the table cells, the images and any reference to another file."""

    def __init__(self):
        super().__init__()
        self.cells, self.images, self.external = [], [], []
        self._in_cell = False

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag in ('td', 'th'):
            self._in_cell = True
            self.cells.append('')
        if tag == 'img':
            self.images.append(attrs['src'])
        for key in ('href', 'src'):
            if key in attrs and not attrs[key].startswith('data:'):
                self.external.append(attrs[key])

    def handle_endtag(self, tag):
        if tag in ('td', 'th'):
            self._in_cell = False

    def handle_data(self, data):
        if self._in_cell:
            self.cells[-1] += data


def test_the_page_holds_every_table_cell_and_every_figure(tmp_path):
    """The markdown tables become HTML tables; each PNG is embedded byte for byte."""
    plt = pyplot()
    pngs = {}
    (tmp_path / 'studies').mkdir()
    for name in ('free_fz.png', 'studies/length_free.png'):
        fig, ax = plt.subplots(figsize=(2, 2))
        ax.plot([0, 1], [1, 0])
        fig.savefig(tmp_path / name)
        plt.close(fig)
        pngs[name] = (tmp_path / name).read_bytes()
    lines = ['# Title', '', 'Made by `tirecav report`.', '',
             '| claim | seed | computed |', '|---|---|---|', '| f_010 <cavity> | 225 | 226.1 |',
             '', '- `free_fz.png`']
    write_html(str(tmp_path / 'report.html'), lines, str(tmp_path))
    page = Page()
    page.feed((tmp_path / 'report.html').read_text(encoding='utf-8'))
    assert page.cells == ['claim', 'seed', 'computed', 'f_010 <cavity>', '225', '226.1']
    assert page.external == []
    got = sorted(base64.b64decode(src.split(',', 1)[1]) for src in page.images)
    assert got == sorted(pngs.values())
