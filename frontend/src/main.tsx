/** Entry point: mounts the app. */
import { render } from "preact";
import { App } from "./app";
import { lang, setLang } from "./i18n";
import "./styles.css";

setLang(lang.get());
render(<App />, document.getElementById("app")!);
