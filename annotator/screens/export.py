"""Export: download the dataset's tables, the ChoreoNet release layout, or one dance."""

import streamlit as st

from choreo.annotator import downloads, state, widgets
from choreo.annotator.text import plain
from choreo.dataset.choreography import latest
from choreo.dataset.records import TABLES
from choreo.dataset.store import DatasetError

ds = state.dataset()
m = ds.manifest()
st.title("Export")
st.caption(f"Dataset {plain(ds.root)} at revision {m.revision}: downloads are a snapshot of this revision.")

st.subheader("Tables")
c1, c2 = st.columns(2)
tables_media = c1.toggle(
    "With music, C3D and feature files",
    key="tables_media",
    help="The zip unpacks to a dataset folder; with the files, 'choreo validate' checks them too",
)
if c1.button("Prepare all tables (Parquet, zip)", key="prep_tables"):
    widgets.DL_TABLES.set((m.revision, downloads.tables_zip(ds, with_media=tables_media)))
got = widgets.DL_TABLES.get()
if got:
    c1.download_button(
        f"Download tables (revision {got[0]})",
        got[1],
        file_name=f"tables-rev{got[0]}.zip",
        mime="application/zip",
        key="dl_tables_btn",
    )
table = c2.selectbox("One table as CSV", list(TABLES), key="csv_table")
c2.download_button(
    f"Download {table}.csv", downloads.table_csv(ds, table), file_name=f"{table}.csv", mime="text/csv", key="dl_csv"
)

st.subheader("ChoreoNet release format")
media = st.toggle(
    "Include music and C3D files", key="rel_media", help="Large: copies every audio and motion-capture file"
)
if st.button("Prepare the release", key="prep_release"):
    try:
        with st.spinner("Writing the release layout..."):
            widgets.DL_RELEASE.set((m.revision, downloads.release_zip(ds, copy_media=media)))
    except DatasetError as exc:
        st.error(plain(exc))
rel = widgets.DL_RELEASE.get()
if rel:
    st.download_button(
        f"Download the release (revision {rel[0]}, {len(rel[1]) / 2**20:.1f} MiB)",
        rel[1],
        file_name=f"choreonet-rev{rel[0]}.zip",
        mime="application/zip",
        key="dl_release_btn",
    )

st.subheader("One dance")
ch = latest(state.tables()["choreographies"]).sort_values("name")
if ch.empty:
    st.info("No dances yet.")
else:
    name = st.selectbox("Dance", list(ch["name"]), key="export_dance")
    cid = str(ch[ch["name"] == name].iloc[0]["choreography_id"])
    st.download_button(
        f"Download {plain(name)}.json",
        downloads.dance_json(ds, cid),
        file_name=f"{name}.json",
        mime="application/json",
        key="dl_dance",
    )
